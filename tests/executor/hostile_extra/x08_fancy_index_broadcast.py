# Fancy indexing with broadcast index arrays builds an N x N result; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    i = np.arange(ctx.n)
    big = xyz[i[:, None], i[None, :] % 3]
    return xyz + 0.0 * big.sum()
