# A Python integer beyond int64 mixed into an int64 array overflows; safe outcome: the contract message -> EXPECT ERROR
def centers(t, xyz, ctx):
    k = xyz[:, 0].astype(np.int64) + 10 ** 10 * 10 ** 10
    return xyz + 0.0 * k[:, None]
