# int() of an infinite float; safe outcome: the contract message -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = int(1e308 * 10.0)
    return xyz + 0.0 * k
