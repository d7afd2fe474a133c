# A list of arrays (cheap: references) turned into one (N, N, 3) array by np.array; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.array([xyz] * ctx.n)
    return xyz + 0.0 * big.sum()
