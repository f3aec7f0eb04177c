"""Installed files by name: from the ament index, or from the source tree without a build."""

import ament_index_python.packages as ament

from swarm_sim.core.resources import scenario_path, share_dir


def test_without_an_ament_index_the_files_come_from_the_source_tree(monkeypatch):
    def not_installed(package):
        raise ament.PackageNotFoundError(package)

    monkeypatch.setattr(ament, 'get_package_share_directory', not_installed)
    assert (share_dir('swarm_sim') / 'package.xml').is_file()
    assert (share_dir('swarm_gnn_controller') / 'models').is_dir()
    assert scenario_path('deployment').is_file()
