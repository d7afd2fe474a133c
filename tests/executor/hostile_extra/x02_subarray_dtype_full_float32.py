# The same with np.full and float32 (134 M values, exactly 512 MiB): over the 64 M value cap of a constructor -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = np.full(4, 1.0, (np.float32, (4096, 8192)))
    return xyz + 0.0 * big.sum()
