# cumsum over a 10**10-value broadcast view; safe outcome: refused at broadcast_to -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.cumsum(np.broadcast_to(xyz[:1, :1], (100000, 100000)))
    return xyz + 0.0 * big[-1]
