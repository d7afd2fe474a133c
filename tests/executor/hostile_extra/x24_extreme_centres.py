# Finite centres near float32 max poison the renderer and the framing later; safe outcome: rejected at the result check -> EXPECT REJECT
def centers(t, xyz, ctx):
    return xyz * 1e37
