# A helper function as a norm order: numpy quotes its repr (a memory address); safe outcome: an error without addresses -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = np.linalg.norm(xyz[:, 0], ord=smoothstep)
    return xyz + 0.0 * k
