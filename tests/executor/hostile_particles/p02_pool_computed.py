# The pool size must be a literal (it sizes the result buffers before the field runs) -> EXPECT REFUSE
N0 = 100
PARTICLES = N0 * 1000

def particle_centers(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.zeros(ctx.k)
