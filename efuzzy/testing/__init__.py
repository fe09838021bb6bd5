"""Conformance checks and hypothesis strategies for efuzzy plug-ins.

One line of test code runs the whole suite for a plug-in, built-in or third party::

    from efuzzy.testing import parametrize_with_checks

    @parametrize_with_checks([MyPlant, MyDesigner])
    def test_conformance(check):
        check()
"""
