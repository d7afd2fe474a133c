# Particle functions without PARTICLES -> EXPECT REFUSE
def particle_centers(t, ctx):
    return np.zeros((10, 3))

def particle_colors(t, ctx):
    return np.zeros((10, 3))

def particle_opacities(t, ctx):
    return np.ones(10)
