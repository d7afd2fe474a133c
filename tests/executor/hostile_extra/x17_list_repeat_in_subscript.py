# List repetition through c[i] *= n on an element that is a list; safe outcome: refused before allocating -> EXPECT MEMORY
def centers(t, xyz, ctx):
    big = [[0.0], [1.0]]
    big[0] *= 10 ** 10
    return xyz.copy()
