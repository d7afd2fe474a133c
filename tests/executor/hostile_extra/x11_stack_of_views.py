# Stacking broadcast views (each under the cap) into one 1.3 GiB array; safe outcome: the allocator cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    view = np.broadcast_to(xyz[:1, :1].astype(np.float64), (60000000, 1))
    big = np.stack([view, view, view])
    return xyz + 0.0 * big.sum()
