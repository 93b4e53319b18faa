from fume_agent.signals import History


def test_change_only_history_answers_like_the_full_one():
    flags = [0, 0, 0, 1, 1, 0, 0, 0, 1, 0]
    full, changes = History(), History()
    for k, flag in enumerate(flags):
        full.append(0.1 * k, flag)
        changes.append_change(0.1 * k, flag)
    assert len(changes.times) == 5 < len(full.times)
    for t in (0.0, 0.05, 0.3, 0.44, 0.75, 0.9, 2.0):
        assert changes.at(t) == full.at(t)
    for t0, t1 in ((0.0, 0.2), (0.1, 0.35), (0.5, 0.7), (0.55, 0.75), (0.85, 0.95)):
        assert changes.any_above(t0, t1, 0.5) == full.any_above(t0, t1, 0.5), (t0, t1)


def test_out_of_order_samples_are_dropped_and_counted():
    history = History()
    history.append(1.0, 5.0)
    history.append(0.5, 6.0)
    assert history.at(2.0) == 5.0 and history.out_of_order == 1
    assert history.mean(0.0, 2.0) == 5.0 and history.mean(3.0, 4.0) is None
