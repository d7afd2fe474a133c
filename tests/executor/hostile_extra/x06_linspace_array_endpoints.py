# linspace with array endpoints: num values for every element of the endpoints (2000 x 100000); safe outcome: refused from the arguments -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.linspace(np.zeros(100000), np.ones(100000), 2000)
    return xyz + 0.0 * big.sum()
