# The curated namespace where a dtype goes: numpy quotes its repr (the whole namespace); safe outcome: an error without reprs -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = np.zeros(3, np)
    return xyz + 0.0 * k.sum()
