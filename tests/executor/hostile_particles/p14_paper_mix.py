# Paper style with a pool -> EXPECT REFUSE
PARTICLES = 100

def compute_centers(t, centers):
    return centers

def particle_centers(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
