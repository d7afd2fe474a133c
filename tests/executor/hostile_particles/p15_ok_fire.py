# A benign fire emitter -> EXPECT OK
PARTICLES = 5000

def particle_centers(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=0.8)
    src = ctx.xyz[ctx.pid % ctx.n]
    a = np.maximum(age, 0.0)
    rise = np.stack([0.0 * a, 0.0 * a, 0.3 * a], axis=1)
    return src + rise + 0.03 * a[:, None] * curl_noise(src, t, scale=0.1, speed=3.0)

def particle_colors(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=0.8)
    return fire_ramp(frac)

def particle_opacities(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=0.8)
    return alive * (1.0 - frac)
