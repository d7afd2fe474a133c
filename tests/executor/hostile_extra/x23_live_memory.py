# Five 458 MiB arrays, each under the per-array cap, 2.2 GiB together; safe outcome: the live-memory cap -> EXPECT MEMORY
def centers(t, xyz, ctx):
    a = np.zeros(60000000)
    b = np.zeros(60000000)
    c = np.zeros(60000000)
    d = np.zeros(60000000)
    e = np.zeros(60000000)
    return xyz + 0.0 * (a[0] + b[0] + c[0] + d[0] + e[0])
