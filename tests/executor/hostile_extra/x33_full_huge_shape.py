# np.full of a 10**12-value shape; safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.full((1000000, 1000000), 0.5)
    return xyz + 0.0 * big[0, 0]
