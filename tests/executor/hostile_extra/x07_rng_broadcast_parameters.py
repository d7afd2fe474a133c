# rng draws with (N, 1) and (1, N) parameters draw N x N values without any size=; safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = ctx.rng.uniform(low=np.zeros((ctx.n, 1)), high=np.ones((1, ctx.n)))
    return xyz + 0.0 * big.sum()
