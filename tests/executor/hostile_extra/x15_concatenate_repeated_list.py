# [xyz] * 100000 (small) concatenated into 2e9 rows; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.concatenate([xyz] * 100000)
    return xyz + 0.0 * big.sum()
