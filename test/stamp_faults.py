"""The faulty increment stream that the INS input tests (offline and live) both send."""


def faulty_order(n):
    """
    Sample indices ``0 ... n-1`` as a faulty sender delivers them: a duplicate of 10, 15 again
    after 20 (out of order), 30-32 missing (a gap of 3).  (The tests drop 40 from one of the
    two increment topics themselves: an unpaired stamp, a gap of 1.)
    """
    order = []
    for k in range(n):
        if k in (30, 31, 32):
            continue
        order.append(k)
        if k == 10:
            order.append(10)
        if k == 20:
            order.append(15)
    return order
