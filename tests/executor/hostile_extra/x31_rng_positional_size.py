# A positional size tuple for rng.random; safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = ctx.rng.random((100000, 100000))
    return xyz + 0.0 * big.sum()
