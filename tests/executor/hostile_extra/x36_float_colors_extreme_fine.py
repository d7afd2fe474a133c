# Extreme but finite colours are clipped to [0, 1] (not an error); safe outcome: runs -> EXPECT OK
def colors(t, rgb, ctx):
    return rgb * 1e30
