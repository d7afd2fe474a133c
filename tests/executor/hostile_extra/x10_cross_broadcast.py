# np.cross of (N, 1, 3) with (1, N, 3): N x N x 3; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.cross(xyz[:, None, :], xyz[None, :, :])
    return xyz + 0.0 * big.sum()
