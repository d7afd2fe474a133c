# np.where over (N, 1) and (1, N) operands: an N x N result; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.where(xyz[:, :1] > 0.0, xyz[:, 0][None, :], 0.0)
    return xyz + 0.0 * big.sum()
