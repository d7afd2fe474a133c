# A positional sub-array dtype multiplies every element: 4 x (4096 x 8192) float64 = 1 GiB past the caps; safe outcome: refused before allocating -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.zeros(4, (np.float64, (4096, 8192)))
    return xyz + 0.0 * big.sum()
