from swarmstage.cli import entry

entry()
