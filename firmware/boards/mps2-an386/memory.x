/* An AGV-class Cortex-M4F controller: 1 MiB of flash, 256 KiB of RAM
   (STM32F4-class). QEMU's mps2-an386 maps 4 MiB at each origin; the
   smaller lengths make the link fail if the firmware outgrows the part. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
