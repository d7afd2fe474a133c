# The helper rng with broadcast loc/scale (normal); safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = seeded_rng(3).normal(xyz[:, :1], xyz[:, 0][None, :])
    return xyz + 0.0 * big.sum()
