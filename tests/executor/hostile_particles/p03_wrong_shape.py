# One particle too many -> EXPECT REJECT
PARTICLES = 1000

def particle_centers(t, ctx):
    return np.zeros((ctx.k + 1, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.zeros(ctx.k)
