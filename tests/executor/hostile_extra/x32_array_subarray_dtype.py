# np.array of the input with a sub-array dtype (N, 3, 4000) float64; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.array(xyz, (np.float64, (4000,)))
    return xyz + 0.0 * big.sum()
