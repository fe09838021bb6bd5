"""Plug-in registry: resolution by name, class or instance; errors; broken entry points."""

from __future__ import annotations

from importlib import metadata

import pytest

import efuzzy
from efuzzy import registry
from efuzzy.errors import PluginNotFoundError, ValidationError
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.plants.henon import Henon


def test_make_by_name_class_and_instance():
    plant = efuzzy.make("plant", "henon", alpha=1.3)
    assert isinstance(plant, Henon) and plant.alpha == 1.3
    learner = registry.make("learner", SSFBeM, rho=0.2)
    assert isinstance(learner, SSFBeM) and learner.rho == 0.2
    assert registry.make("learner", learner) is learner


def test_an_instance_with_parameters_is_rejected():
    with pytest.raises(ValidationError, match=r"parameters \['rho'\].*instance"):
        registry.make("learner", SSFBeM(), rho=0.1)


def test_built_ins_register_through_their_entry_points():
    info = {i.name: i for i in registry.list_plugins("learner")}["ss-fbem"]
    assert info.loaded and info.cls is SSFBeM
    assert info.target == "efuzzy.learners.ssfbem:SSFBeM" and info.origin.startswith("efuzzy ")
    assert SSFBeM.name == "ss-fbem"
    assert "henon" in registry.names("plant")
    assert registry.get("plant", "henon") is Henon and registry.get("plant", Henon) is Henon


def test_unknown_name_suggests_the_closest():
    with pytest.raises(PluginNotFoundError, match="no plant plug-in named 'henom'.*did you mean "
                       "'henon'"):
        registry.make("plant", "henom")


def test_unknown_group_suggests_the_closest():
    with pytest.raises(ValidationError, match="did you mean 'plant'"):
        registry.make("plants", "henon")


def test_unknown_parameter_names_the_valid_ones():
    with pytest.raises(ValidationError) as info:
        registry.make("learner", "ss-fbem", rh=0.2)
    msg = str(info.value)
    assert "'rh'" in msg and "did you mean 'rho'" in msg
    assert "valid: rho, input_matrix" in msg and "forgetting" in msg


def test_neither_name_nor_class_is_rejected():
    with pytest.raises(ValidationError, match="registry name or a class"):
        registry.get("plant", 3.0)


@pytest.fixture
def broken_plugin(monkeypatch):
    """A plant entry point whose module does not exist, next to the real ones."""
    real = metadata.entry_points
    broken = metadata.EntryPoint(name="broken-plant", value="efuzzy_no_such_module:Plant",
                                 group="efuzzy.plants")

    def entry_points(**kwargs):
        found = list(real(**kwargs))
        return found + [broken] if kwargs.get("group") == "efuzzy.plants" else found

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)
    registry.refresh()
    yield broken
    registry.refresh()


def test_a_broken_entry_point_warns_naming_it_and_is_skipped(broken_plugin):
    with pytest.warns(registry.PluginWarning, match="'broken-plant'.*efuzzy_no_such_module.*"
                      "ModuleNotFoundError"):
        plugins = {i.name: i for i in registry.list_plugins("plant")}
    assert not plugins["broken-plant"].loaded and "efuzzy_no_such_module" in (
        plugins["broken-plant"].error)
    assert plugins["henon"].loaded, "a broken plug-in must not hide the others"
    assert "broken-plant" not in registry.names("plant")
    with pytest.raises(PluginNotFoundError, match="'broken-plant' is registered but failed"):
        registry.make("plant", "broken-plant")
    assert isinstance(registry.make("plant", "henon"), Henon)


def test_refresh_forgets_a_plugin_that_went_away(broken_plugin, monkeypatch):
    with pytest.warns(registry.PluginWarning):
        assert "broken-plant" in {i.name for i in registry.list_plugins("plant")}
    monkeypatch.undo()
    registry.refresh()
    assert "broken-plant" not in {i.name for i in registry.list_plugins("plant")}
