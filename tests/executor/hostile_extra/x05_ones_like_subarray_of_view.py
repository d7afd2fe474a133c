# ones_like of a capped view with a sub-array dtype: 60 M x 3 float64 (1.3 GiB); safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    view = np.broadcast_to(xyz[:1, :1], (60000000, 1))
    big = np.ones_like(view, (np.float64, (3,)))
    return xyz + 0.0 * big.sum()
