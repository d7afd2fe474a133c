# astype with a sub-array dtype turns (N, 3) into (N, 3, 64, 64) float64 (1.8 GiB at N = 20000); safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = xyz.astype((np.float64, (64, 64)))
    return xyz + 0.0 * big.sum()
