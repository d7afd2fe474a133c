# A pool without particle_colors -> EXPECT REFUSE
PARTICLES = 100

def particle_centers(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
