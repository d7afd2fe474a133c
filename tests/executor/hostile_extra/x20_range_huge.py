# range(10**24): len() of it overflows C ssize_t; safe outcome: the range cap with its own message -> EXPECT ERROR
def centers(t, xyz, ctx):
    for i in range(10 ** 12 * 10 ** 12):
        pass
    return xyz.copy()
