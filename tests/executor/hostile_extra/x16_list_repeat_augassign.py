# List repetition through *= (not a BinOp) to 10**10 items; safe outcome: refused before allocating -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = [0.0]
    big *= 10 ** 10
    return xyz.copy()
