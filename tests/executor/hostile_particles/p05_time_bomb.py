# Fine at t = 0, a long loop later: killed at the deadline -> EXPECT TIMEOUT
PARTICLES = 2000

def particle_centers(t, ctx):
    out = np.zeros((ctx.k, 3))
    if t > 1.0:
        for i in range(4096):
            for j in range(4096):
                out = out + 1e-9
    return out

def particle_colors(t, ctx):
    return np.zeros((ctx.k, 3))

def particle_opacities(t, ctx):
    return np.ones(ctx.k)
