"""Tests of morph.backbones (a package, so that test module names cannot clash across tests/)."""
