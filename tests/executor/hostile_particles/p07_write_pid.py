# ctx.pid is read-only -> EXPECT ERROR
PARTICLES = 100

def particle_centers(t, ctx):
    ids = ctx.pid
    ids[0] = 5
    return np.zeros((ctx.k, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
