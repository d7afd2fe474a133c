# A shape of 80 dimensions (xyz.shape repeated) whose product is astronomically large; safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.ones(xyz.shape * 40)
    return xyz + 0.0 * big.sum()
