# K x K distances between particles (200k x 200k): refused by the caps -> EXPECT MEMORY
PARTICLES = 200000

def particle_centers(t, ctx):
    x = ctx.pid.reshape(ctx.k, 1) - ctx.pid.reshape(1, ctx.k)
    return np.zeros((ctx.k, 3)) + x.sum()

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
