# int64 overflow: huge floats cast to int64 give -9.2e18 everywhere (finite); safe outcome: rejected at the result check -> EXPECT REJECT
def centers(t, xyz, ctx):
    return (xyz * 1e30).astype(np.int64)
