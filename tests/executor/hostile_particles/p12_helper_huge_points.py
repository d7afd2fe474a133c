# A helper asked for 64M x 3 points: the allocation caps hold inside helpers too -> EXPECT MEMORY
PARTICLES = 100

def particle_centers(t, ctx):
    p = np.zeros((67108864, 3))
    return ballistic(t, p, p, ctx)[:ctx.k]

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
