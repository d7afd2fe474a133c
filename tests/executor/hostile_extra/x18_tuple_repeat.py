# Tuple repetition of xyz.shape to 2e9 items; safe outcome: refused before allocating -> EXPECT MEMORY
def centers(t, xyz, ctx):
    s = xyz.shape * 10 ** 9
    return xyz.copy()
