# A pool over the cap is refused before anything runs -> EXPECT REFUSE
PARTICLES = 10_000_000

def particle_centers(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.zeros(ctx.k)
