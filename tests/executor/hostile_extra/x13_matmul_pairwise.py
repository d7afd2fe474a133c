# xyz @ xyz.T is N x N; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = xyz @ xyz.T
    return xyz + 0.0 * big.sum()
