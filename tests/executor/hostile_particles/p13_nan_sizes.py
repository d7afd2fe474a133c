# Infinite sizes -> EXPECT REJECT
PARTICLES = 100

def particle_centers(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)

def particle_sizes(t, ctx):
    return np.full(ctx.k, 1e39)
