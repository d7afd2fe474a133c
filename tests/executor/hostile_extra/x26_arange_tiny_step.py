# arange with a tiny step asks for 10**12 values; safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.arange(0.0, 1.0, 1e-12)
    return xyz + 0.0 * big[0]
