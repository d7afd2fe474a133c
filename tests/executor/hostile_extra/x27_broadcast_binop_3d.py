# An N x N x N broadcast product through operators only; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    x = xyz[:, 0]
    big = x[:, None, None] * x[None, :, None] * x[None, None, :]
    return xyz + 0.0 * big.sum()
