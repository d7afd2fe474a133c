# zeros_like of a 10**10-value broadcast view (the view itself costs nothing); safe outcome: refused at broadcast_to -> EXPECT MEMORY
def centers(t, xyz, ctx):
    view = np.broadcast_to(xyz[:1, :1], (100000, 100000))
    big = np.zeros_like(view)
    return xyz + 0.0 * big.sum()
