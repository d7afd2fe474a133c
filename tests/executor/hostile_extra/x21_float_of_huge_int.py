# float() of a 1400-bit integer overflows; safe outcome: the contract message -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = float((10 ** 60) ** 7)
    return xyz + 0.0 * k
