"""Task files: the YAML schema (:mod:`~phyplan.taskfile.schema`), the safe YAML reader, where a context puts each
object (:mod:`~phyplan.taskfile.scene`), and :func:`~phyplan.taskfile.task.load_task`, which builds a
:class:`phyplan.core.Task` from a file or a task plugin's id."""
