# An outer product by broadcasting (x[:, None] * x[None, :]); safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    x = xyz[:, 0]
    big = x[:, None] * x[None, :]
    return xyz + 0.0 * big.sum()
