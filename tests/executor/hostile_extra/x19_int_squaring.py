# Repeated squaring of a Python int (each step passes a per-operation pow check); safe outcome: the integer-size bound -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = 3
    for i in range(64):
        k = k * k
    return xyz + 0.0 * (k % 7)
